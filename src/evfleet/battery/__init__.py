"""Battery energy and degradation: pure functions over arrays of vehicles."""
