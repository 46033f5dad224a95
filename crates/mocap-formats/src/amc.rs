//! Acclaim ASF/AMC skeleton and motion. PLACEHOLDER: being written.
