"""Demand replay: time-ordered job arrays from a canonical trip table (paper "Demand Model")."""
