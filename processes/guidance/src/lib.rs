//! netinspect-guidance
