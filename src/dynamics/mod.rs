//! dynamics (under construction)
