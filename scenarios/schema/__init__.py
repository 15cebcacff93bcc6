"""Scenario files: the declared keys with their ranges, the scenario dataclasses, events and faults."""
