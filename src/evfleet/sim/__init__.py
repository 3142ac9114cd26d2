"""The simulation engine: clock, advance_until, scheduler API (SimView, orders), recorder."""
