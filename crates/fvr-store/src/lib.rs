//! Memory-mapped, compressed spectrum stores (see formats/spectrum.md). Work in progress.
