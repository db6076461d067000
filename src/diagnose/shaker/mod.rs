//! Shaker-test diagnosis (issue 7): placeholder, being built.
