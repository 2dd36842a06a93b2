//! netinspect-detector
