"""Example deploy files, installed as package data; ``neuroctl models`` lists them."""
