//! netinspect-control
