//! netinspect-plant
