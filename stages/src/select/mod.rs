//! Selection procedures over score tables and their quality measures. Not implemented yet.
