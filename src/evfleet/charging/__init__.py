"""Charging stations, ports, queues and power allocation under site and grid limits."""
