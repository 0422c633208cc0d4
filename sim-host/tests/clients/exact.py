"""Floats as their shortest round-trip decimal (Python's repr), as strings: the Rust tests parse
them with `str::parse::<f64>`, which is exact, and so compare bits with the CSV's cells."""


def exact(v):
    """`v` with every float a string."""
    if isinstance(v, float):
        return repr(v)
    if isinstance(v, list):
        return [exact(x) for x in v]
    if isinstance(v, dict):
        return {k: exact(x) for k, x in v.items()}
    return v
