"""Imitation of the MPC teacher: the LSTMSNN, NN-only and LSTM-only policies and their training."""
