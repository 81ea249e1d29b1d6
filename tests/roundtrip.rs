//! Every file the project writes, read back by the project's own reader.
