"""The core beneath every face: the design document and its loading, the task registry and its
runners, the requirements. Imports nothing of the adapters (gtp.service)."""
