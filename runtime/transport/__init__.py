"""Transports: how set points, measurements and inputs travel (Zenoh or CAN), behind one interface."""
