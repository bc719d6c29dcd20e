# Request/response cases of the pioneer host suite (the suite plays ARIA, a robot is on the
# port). Before each case the suite sends CLOSE(1) and discards input, so the robot is in
# its sync wait state: it echoes SYNC0 and SYNC1 and skips bytes before FA FB.
# Expected bytes are literal: the SYNC packets printed in the Pioneer 2/3 manuals (P2MAN
# p43, P3MAN p33); ARCOS echoes them verbatim while waiting. See docs/conformance_pioneer.md.
cases:
  - name: sync0_echo
    doc: SYNC0 is echoed verbatim while the robot waits for a client (P3MAN p33)
    send: "FA FB 03 00 00 00"
    expect: "FA FB 03 00 00 00"
    within: 1.0

  - name: sync1_echo
    doc: SYNC1 is echoed verbatim while the robot waits for a client (P3MAN p33)
    send: "FA FB 03 01 00 01"
    expect: "FA FB 03 01 00 01"

  - name: modem_string_then_sync0
    doc: ARIA's "WMS2\r" before SYNC0 on a serial port (ArRobot.cpp:1033-1036) is skipped
    send: ["57 4D 53 32 0D", "FA FB 03 00 00 00"]
    gap: 0.05
    expect: "FA FB 03 00 00 00"

  - name: noise_then_sync0
    doc: line noise (a stray FA, FB, random bytes) before FA FB is skipped and SYNC0 answered
    send: "00 FF 55 AA FA 12 FB 7E 33 FA FB 03 00 00 00"
    expect: "FA FB 03 00 00 00"

  - name: bad_checksum_is_dropped
    doc: a SYNC0 with a wrong checksum is dropped, not echoed (ArRobotPacketReceiver.cpp:278)
    send: "FA FB 03 00 00 01"
    expect: silence
    within: 0.3
