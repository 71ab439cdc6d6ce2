//! Integration tests that cross processes or actors live in tests/tests/.
