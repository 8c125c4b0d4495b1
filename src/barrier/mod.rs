//! barrier (under construction)
