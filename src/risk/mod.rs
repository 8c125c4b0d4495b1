//! risk (under construction)
