"""Engine-agnostic gateway: wire schema, key space, Engine interface, host loop and client."""
