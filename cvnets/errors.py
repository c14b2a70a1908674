"""Errors a user can cause. The CLI prints their message without a traceback and exits non-zero."""


class CvnetsError(Exception):
    """Base for problems in the user's config, files or inputs."""


class ConfigError(CvnetsError, ValueError):
    """A configuration value is invalid; the message names the key and what is valid."""


class DataError(CvnetsError, ValueError):
    """An input file or dataset is invalid; the message names the file."""
