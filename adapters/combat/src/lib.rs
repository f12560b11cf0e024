//! Built-in SMAC-like combat simulator (see issue: combat sim).
