//! diffopt (under construction)
