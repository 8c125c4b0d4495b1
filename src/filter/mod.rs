//! filter (under construction)
