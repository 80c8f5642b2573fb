"""Reading and writing what vfsensor consumes and produces: logs, tables, recordings."""
