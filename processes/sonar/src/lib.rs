//! netinspect-sonar
