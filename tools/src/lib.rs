//! netinspect-tools
