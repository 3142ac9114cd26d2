"""Charging policies and dispatchers; they read a SimView and return orders."""
