//! Python module (filled in by the bindings work).
