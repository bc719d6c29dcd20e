# Beacon strobe bus, host-role cases: the suite is the base station, beacons are on the port.
#
# Frames as docs/dtmf.md (Strobe wire) draws them: A5 addr cmd len payload crc8 for a
# request, 5A addr cmd|80 len payload crc8 for a reply. {crc} is the CRC-8/MAXIM of the
# bytes before it, the sync byte left out ({badcrc}: the same with every bit flipped).
# Placeholders: {beacon} (each address of the option beacon: for_each), {foreign},
# {burst_ms}. A reply must also pass wires.dtmf.validate (a key byte that is a DTMF key,
# the right payload length, ...).
cases:
  - name: ping
    doc: PING is answered by a pong carrying a key, a level and a firmware byte (3 bytes)
    for_each: beacon
    send: "A5 {beacon} 02 00 {crc}"
    expect: "5A {beacon} 82 03 ?? ?? ?? {crc}"
    within: 0.25

  - name: ping_bad_crc
    doc: a PING whose CRC byte is wrong gets no reply (the frame is an error and dropped)
    for_each: beacon
    send: "A5 {beacon} 02 00 {badcrc}"
    expect: silence
    within: 0.2

  - name: foreign_address
    doc: a PING to an address no beacon has gets no reply
    send: "A5 {foreign} 02 00 {crc}"
    expect: silence
    within: 0.2

  - name: broadcast_ping
    doc: a PING to address 0 gets no reply (only SET may be broadcast; all beacons would answer at once)
    send: "A5 00 02 00 {crc}"
    expect: silence
    within: 0.2

  - name: unknown_command
    doc: a request with command 0x09 (no such command), CRC right, gets no reply
    for_each: beacon
    send: "A5 {beacon} 09 00 {crc}"
    expect: silence
    within: 0.2

  - name: wrong_length
    doc: a PING with a 1-byte payload (PING has none), CRC right, gets no reply
    for_each: beacon
    send: "A5 {beacon} 02 01 00 {crc}"
    expect: silence
    within: 0.2

  - name: truncated_then_resync
    doc: a PING cut before its CRC gets no reply; the whole PING sent next is answered
    for_each: beacon
    steps:
      - send: "A5 {beacon} 02 00"
        expect: silence
        within: 0.2
      - send: "A5 {beacon} 02 00 {crc}"
        expect: "5A {beacon} 82 03 ?? ?? ?? {crc}"
        within: 0.25

  - name: fire_no_reply
    doc: FIRE (burst, seq 7) is not answered on the bus (FIRE has no reply)
    for_each: beacon
    send: "A5 {beacon} 01 02 {burst_ms} 07 {crc}"
    expect: silence
    within: 0.2
