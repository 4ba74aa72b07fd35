"""Edge loaders: files (YAML) turned into core objects. The math core never reads files."""
