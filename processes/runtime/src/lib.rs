//! netinspect-runtime
