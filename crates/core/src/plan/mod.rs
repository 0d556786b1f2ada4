//! Compensation planning (SPEC §5): from under-excavated cells to safe cutting-head and cylinder commands.
