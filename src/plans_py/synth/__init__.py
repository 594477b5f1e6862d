"""The rule-based synthesizer: specifications, filtering, sketches, solver backends, search."""
