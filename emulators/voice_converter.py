"""``python -m emulators.voice_converter --port PATH|URL``: the voice-command protocol
converter (:class:`emulators.voice.VoiceConverter`) on a real port, facing a real voice PC.

Each known command line pulses ``voice.<COMMAND>`` in the converter's world signals; the
capture and the counters show what arrived. See ``docs/voice.md``.
"""

from __future__ import annotations

from emulators.voice import VoiceConverter

__all__ = ["VoiceConverter"]

if __name__ == "__main__":
    from bench.standalone import main

    main("voice_converter")
