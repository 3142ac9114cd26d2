"""Zone-to-zone travel-time and distance model learned from real trips (paper "Traffic Model")."""
