"""What one request may ask of the GPU host, and the errors that say no (each maps to an HTTP status)."""

from __future__ import annotations

from dataclasses import dataclass

from embody.errors import EmbodyError


@dataclass(frozen=True)
class Limits:
    """Why bounded: a GPU host serves several robots; one huge upload or hour-long utterance must not
    starve the others or run it out of memory."""

    max_upload_bytes: int = 50 * 1024 * 1024  # all files of one request together
    max_speech_s: float = 120.0  # the main agent's audio
    queue_size: int = 4  # jobs waiting behind the one running; one more gets 503
    min_speech_s: float = 1.0 / 30.0  # one motion frame


class ServeError(EmbodyError):
    """A service that cannot start as asked (exit 2)."""


class RequestError(Exception):
    """A request refused with an HTTP status and a one-line message for the client."""

    status = 400

    def __init__(self, message: str, status: int | None = None):
        super().__init__(message)
        if status is not None:
            self.status = status


class TooLarge(RequestError):
    status = 413


class Busy(RequestError):
    status = 503


class Unauthorized(RequestError):
    status = 401
