//! Model report.
