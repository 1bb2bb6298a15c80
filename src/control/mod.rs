//! Pure controller math (see the crate docs).
