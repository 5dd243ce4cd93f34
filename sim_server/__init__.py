"""The built-in ACS-like engine: geodesy, entities, flight, sensors, scenarios."""
