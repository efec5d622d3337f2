"""Robust CoM regions."""
