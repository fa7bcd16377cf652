# PyVISA-sim definition of two precision DC current sources (Keithley 2400-style SCPI), one for
# the bias solenoid and one for the short (Phi_B) coil. Used by the tests and by
# `gctl driver serve scpi-coils --driver-set visa_library=@sim`; real hardware answers the same
# commands at its own VISA resource string.
spec: "1.1"
devices:
  current source:
    eom:
      GPIB INSTR:
        q: "\n"
        r: "\n"
      TCPIP INSTR:
        q: "\n"
        r: "\n"
    error:
      error_queue:
        - q: "SYST:ERR?"
          default: '0,"No error"'
          command_error: '-100,"Command error"'
    dialogues:
      - q: "*IDN?"
        r: "KEITHLEY INSTRUMENTS INC.,MODEL 2400,0000000,C32 (PyVISA-sim)"
      - q: "*CLS"
    properties:
      current:
        default: 0.0
        getter:
          q: "SOUR:CURR?"
          r: "{:+.9E}"
        setter:
          q: "SOUR:CURR {:.9E}"
        specs:
          min: -1.05
          max: 1.05
          type: float
      output:
        default: "OFF"
        getter:
          q: "OUTP?"
          r: "{:s}"
        setter:
          q: "OUTP {:s}"
        specs:
          valid: ["ON", "OFF"]
          type: str
resources:
  GPIB0::12::INSTR:
    device: current source
  GPIB0::13::INSTR:
    device: current source
