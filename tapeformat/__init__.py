"""tapeformat."""
