# The Dynamixel servo catalogue: every per-model fact that the driver (embody.servo.bus), the emulator
# (sim.servos), validation's motor model (embody.servo.profile) and docs/servos.md use. Only
# embody/servo/tables.py reads this file; everything else asks tables.py. Nothing here is code.
#
# Sources: the ROBOTIS e-manual (https://emanual.robotis.com), one page per model; `source:` on each
# family names the page the family's shared values come from, `page:` on a model its own page. Values
# were read from the e-manual's own pages and spec data (ROBOTIS-GIT/emanual: docs/en/dxl/**, _data/
# dxl_x_info.yml, dxl_mx_info.yml). Where the e-manual gives no figure the key is left out and a
# comment says so: nothing here is estimated.
#
# Layout of an entry (a family's keys are the defaults of its models; a model's keys override them):
#   family            the family entry whose defaults apply
#   page              the model's e-manual page (the citation for its own numbers)
#   aliases           other spellings accepted for the name (connector suffixes, old names)
#   axes              2 for the dual-axis 2XL430/2XC430: two ids, each with its own control table
#   motor             datasheet figures at rated_voltage_v (the e-manual's recommended voltage, the one
#                     printed in bold there): no_load_rpm, stall_torque_nm, stall_current_a; and the
#                     input range input_voltage_v [lo, hi]
#   firmware          one entry per Protocol the model's firmware speaks, each a control table:
#     layout          x  = the X-series Protocol 2.0 table (MX(2.0) uses it too), built in tables.py
#                     p1 = the Protocol 1.0 AX/MX table
#     model_number    what a Ping returns
#     reachable_as_1  the X table can also be reached through Protocol 1.0 (Protocol_Type 1)
#     ...             the table's per-model values (defaults and ranges; see tables.py's builders)
#
# Known gaps (left out, not estimated):
#   * XC330 / XL330 have no Protocol 1.0 mode (Protocol_Type 2 or 22 only), so no "@1.0" table.
#   * The XH430-V210 page states no current unit; its twin XH430-V350 (same motor, same Current_Limit
#     689) states 1.34 mA, which is used for both and marked below.
#   * The XH430-W210 page is the old format without units; 2.69 mA is the XH430-W350 page's unit (same
#     motor, same Current_Limit 648), marked below.
#   * XC430-T150BB / T240BB answer Ping with the same model numbers as XC430-W150 / W240 (1070 / 1080):
#     a Ping cannot tell them apart, so the W name is what a Ping reports.

families:
  XL330:
    source: https://emanual.robotis.com/docs/en/dxl/x/xl330-m288/
    motor: {rated_voltage_v: 5.0, input_voltage_v: [3.7, 6.0]}
    firmware:
      "2.0":
        layout: x
        temperature_limit: 70
        voltage_limit: [35, 70]          # Min, Max_Voltage_Limit defaults, 0.1 V
        voltage_limit_range: [31, 70]
        current_unit_ma: 1.0
        velocity_limit_max: 2047
        shutdown: 53
        baud_max: 6
        protocol_types: [2, 22]
        pwm_slope: 140
        indirect: [20]                   # one region: Indirect_Address 1..20 at 168, data at 208
        startup_configuration: true
        backup_ready: true
  XC330:
    source: https://emanual.robotis.com/docs/en/dxl/x/xc330-m288/
    firmware:
      "2.0":
        layout: x
        temperature_limit: 70
        current_unit_ma: 1.0             # measured at the supply, not the motor phase (e-manual note)
        velocity_limit_max: 2047
        baud_max: 6
        protocol_types: [2, 22]
        indirect: [20]
        startup_configuration: true
        backup_ready: true
  XL430:
    source: https://emanual.robotis.com/docs/en/dxl/x/xl430-w250/
    motor: {rated_voltage_v: 11.1, input_voltage_v: [6.5, 12.0]}
    firmware:
      "2.0":
        layout: x
        reachable_as_1: true
        temperature_limit: 72
        voltage_limit: [60, 140]
        voltage_limit_range: [60, 140]
        operating_modes: [1, 3, 4, 16]   # no current sensing: Present_Load (0.1 %), no Goal_Current
        startup_configuration: true
        backup_ready: true
  XC430:
    source: https://emanual.robotis.com/docs/en/dxl/x/xc430-w150/
    motor: {rated_voltage_v: 12.0, input_voltage_v: [6.5, 14.8]}
    firmware:
      "2.0":
        layout: x
        reachable_as_1: true
        temperature_limit: 80
        voltage_limit: [60, 160]
        voltage_limit_range: [60, 160]
        velocity_gains: [1920, 100]
        operating_modes: [1, 3, 4, 16]   # Present_Load, no current control
        startup_configuration: true
        backup_ready: true
  XM430:
    source: https://emanual.robotis.com/docs/en/dxl/x/xm430-w210/
    motor: {rated_voltage_v: 12.0, input_voltage_v: [10.0, 14.8]}
    firmware:
      "2.0":
        layout: x
        reachable_as_1: true
        temperature_limit: 80
        voltage_limit: [95, 160]
        voltage_limit_range: [95, 160]
        current_unit_ma: 2.69
        velocity_gains: [1920, 100]
        position_gains: [0, 0, 800]
        startup_configuration: true
        backup_ready: true
  XM540:
    source: https://emanual.robotis.com/docs/en/dxl/x/xm540-w270/
    motor: {rated_voltage_v: 12.0, input_voltage_v: [10.0, 14.8]}
    firmware:
      "2.0":
        layout: x
        reachable_as_1: true
        temperature_limit: 80
        voltage_limit: [95, 160]
        voltage_limit_range: [95, 160]
        current_limit: 2047
        current_unit_ma: 2.69
        velocity_gains: [1920, 100]
        position_gains: [0, 0, 800]
        external_ports: true
        startup_configuration: true
        backup_ready: true
  XH430:
    source: https://emanual.robotis.com/docs/en/dxl/x/xh430-w350/
    firmware:
      "2.0":
        layout: x
        reachable_as_1: true
        temperature_limit: 80
        velocity_gains: [1920, 100]
        startup_configuration: true
        backup_ready: true
  XH540:
    source: https://emanual.robotis.com/docs/en/dxl/x/xh540-w270/
    firmware:
      "2.0":
        layout: x
        reachable_as_1: true
        temperature_limit: 80
        current_limit: 2047
        current_unit_ma: 2.69
        velocity_gains: [1920, 100]
        position_gains: [0, 0, 800]
        external_ports: true
        startup_configuration: true
        backup_ready: true
  MX:
    source: https://emanual.robotis.com/docs/en/dxl/mx/mx-28/
    motor: {rated_voltage_v: 12.0, input_voltage_v: [10.0, 14.8]}
    firmware:
      "1.0":
        layout: p1
        mx: true                         # PID gains, multi-turn offset, realtime tick, bulk read, reboot
        ticks_per_rev: 4096
        position_max: 4095
        temperature_limit: 80
        voltage_limit: [60, 160]
        velocity_unit_rpm: 0.114
        baud_default: 34
      "2.0":                             # MX(2.0) under Protocol_Type 1 is not modelled: "@1.0" is the
        layout: x                        # original Protocol 1.0 firmware's table
        temperature_limit: 80
        voltage_limit: [95, 160]
        voltage_limit_range: [95, 160]
        velocity_gains: [1920, 100]
        position_gains: [0, 0, 850]
        acceleration_limit: true
  AX:
    source: https://emanual.robotis.com/docs/en/dxl/ax/ax-12a/
    motor: {rated_voltage_v: 12.0, input_voltage_v: [9.0, 12.0]}
    firmware:
      "1.0":
        layout: p1
        mx: false                        # compliance margins/slopes instead of PID, no bulk read
        ticks_per_rev: 1228.8            # 1024 ticks over 300 degrees
        position_max: 1023
        voltage_limit: [60, 140]
        velocity_unit_rpm: 0.111
        baud_default: 1

models:
  XL330-M077:
    family: XL330
    page: https://emanual.robotis.com/docs/en/dxl/x/xl330-m077/
    aliases: [XL330-M077-T]
    motor: {no_load_rpm: 383, stall_torque_nm: 0.215, stall_current_a: 1.47}
    firmware:
      "2.0": {model_number: 1190, current_limit: 1750, velocity_limit: 1620,
              velocity_gains: [400, 40], position_gains: [0, 400, 400]}
  XL330-M288:
    family: XL330
    page: https://emanual.robotis.com/docs/en/dxl/x/xl330-m288/
    aliases: [XL330-M288-T]
    motor: {no_load_rpm: 103, stall_torque_nm: 0.52, stall_current_a: 1.47}
    firmware:
      "2.0": {model_number: 1200, current_limit: 1750, velocity_limit: 445,
              velocity_gains: [1600, 180], position_gains: [0, 0, 400]}
  XC330-M181:
    family: XC330
    page: https://emanual.robotis.com/docs/en/dxl/x/xc330-m181/
    aliases: [XC330-M181-T]
    motor: {rated_voltage_v: 5.0, input_voltage_v: [3.7, 6.0],
            no_load_rpm: 129, stall_torque_nm: 0.60, stall_current_a: 1.80}
    firmware:
      "2.0": {model_number: 1230, voltage_limit: [35, 70], voltage_limit_range: [31, 70],
              current_limit: 2352, velocity_limit: 545, pwm_slope: 140,
              velocity_gains: [1400, 100], position_gains: [500, 0, 1200]}
  XC330-M288:
    family: XC330
    page: https://emanual.robotis.com/docs/en/dxl/x/xc330-m288/
    aliases: [XC330-M288-T]
    motor: {rated_voltage_v: 5.0, input_voltage_v: [3.7, 6.0],
            no_load_rpm: 81, stall_torque_nm: 0.93, stall_current_a: 1.80}
    firmware:
      "2.0": {model_number: 1240, voltage_limit: [35, 70], voltage_limit_range: [31, 70],
              current_limit: 2352, velocity_limit: 350, pwm_slope: 140,
              velocity_gains: [1600, 50], position_gains: [500, 0, 1100]}
  XC330-T181:
    family: XC330
    page: https://emanual.robotis.com/docs/en/dxl/x/xc330-t181/
    aliases: [XC330-T181-T]
    motor: {rated_voltage_v: 11.1, input_voltage_v: [6.5, 12.0],
            no_load_rpm: 104, stall_torque_nm: 0.76, stall_current_a: 0.80}
    firmware:
      "2.0": {model_number: 1210, voltage_limit: [55, 140], voltage_limit_range: [55, 140],
              current_limit: 910, velocity_limit: 510, pwm_slope: 255,
              velocity_gains: [1200, 40], position_gains: [0, 0, 900]}
  XC330-T288:
    family: XC330
    page: https://emanual.robotis.com/docs/en/dxl/x/xc330-t288/
    aliases: [XC330-T288-T]
    motor: {rated_voltage_v: 11.1, input_voltage_v: [6.5, 12.0],
            no_load_rpm: 65, stall_torque_nm: 0.92, stall_current_a: 0.80}
    firmware:
      "2.0": {model_number: 1220, voltage_limit: [55, 140], voltage_limit_range: [55, 140],
              current_limit: 910, velocity_limit: 320, pwm_slope: 255,
              velocity_gains: [1200, 40], position_gains: [0, 0, 900]}
  XL430-W250:
    family: XL430
    page: https://emanual.robotis.com/docs/en/dxl/x/xl430-w250/
    aliases: [XL430-W250-T]
    motor: {no_load_rpm: 57, stall_torque_nm: 1.4, stall_current_a: 1.3}
    firmware:
      "2.0": {model_number: 1060, velocity_limit: 265,
              velocity_gains: [1000, 100], position_gains: [4000, 0, 640]}
  2XL430-W250:
    family: XL430
    page: https://emanual.robotis.com/docs/en/dxl/x/2xl430-w250/
    aliases: [2XL430-W250-T]
    axes: 2
    motor: {no_load_rpm: 57, stall_torque_nm: 1.4, stall_current_a: 1.3}
    firmware:
      "2.0": {model_number: 1090, velocity_limit: 250,
              velocity_gains: [1800, 100], position_gains: [2000, 0, 640]}
  XC430-W150:
    family: XC430
    page: https://emanual.robotis.com/docs/en/dxl/x/xc430-w150/
    aliases: [XC430-W150-T]
    motor: {no_load_rpm: 106, stall_torque_nm: 1.6, stall_current_a: 1.4}
    firmware:
      "2.0": {model_number: 1070, velocity_limit: 460, moving_threshold: 20, position_gains: [0, 0, 460]}
  XC430-W240:
    family: XC430
    # Control-table defaults read from the XC430-T240BB page, which is the W240 page with ball bearings
    # ("other specifications are the same as the existing XC430 series"); specs from the W240 data.
    page: https://emanual.robotis.com/docs/en/dxl/x/xc430-w240/
    aliases: [XC430-W240-T]
    motor: {no_load_rpm: 70, stall_torque_nm: 1.9, stall_current_a: 1.4}
    firmware:
      "2.0": {model_number: 1080, velocity_limit: 306, position_gains: [0, 0, 700]}
  XC430-T150BB:
    family: XC430
    # Same motor and control table as the XC430-W150 (the page says so); Ping returns 1070 for both.
    page: https://emanual.robotis.com/docs/en/dxl/x/xc430-t150bb/
    aliases: [XC430-T150BB-T, XC430-T150]
    motor: {no_load_rpm: 106, stall_torque_nm: 1.6, stall_current_a: 1.4}
    firmware:
      "2.0": {model_number: 1070, velocity_limit: 460, moving_threshold: 20, position_gains: [0, 0, 460]}
  XC430-T240BB:
    family: XC430
    page: https://emanual.robotis.com/docs/en/dxl/x/xc430-t240bb/
    aliases: [XC430-T240BB-T, XC430-T240]
    motor: {no_load_rpm: 70, stall_torque_nm: 1.9, stall_current_a: 1.4}
    firmware:
      "2.0": {model_number: 1080, velocity_limit: 306, position_gains: [0, 0, 700]}
  2XC430-W250:
    family: XC430
    page: https://emanual.robotis.com/docs/en/dxl/x/2xc430-w250/
    aliases: [2XC430-W250-T]
    axes: 2
    motor: {no_load_rpm: 64, stall_torque_nm: 1.8, stall_current_a: 1.4}
    firmware:
      "2.0": {model_number: 1160, velocity_limit: 275, position_gains: [0, 0, 700]}
  XM430-W210:
    family: XM430
    page: https://emanual.robotis.com/docs/en/dxl/x/xm430-w210/
    aliases: [XM430-W210-T, XM430-W210-R]
    motor: {no_load_rpm: 77, stall_torque_nm: 3.0, stall_current_a: 2.3}
    firmware:
      "2.0": {model_number: 1030, current_limit: 1193, velocity_limit: 330}
  XM430-W350:
    family: XM430
    page: https://emanual.robotis.com/docs/en/dxl/x/xm430-w350/
    aliases: [XM430-W350-T, XM430-W350-R]
    motor: {no_load_rpm: 46, stall_torque_nm: 4.1, stall_current_a: 2.3}
    firmware:
      "2.0": {model_number: 1020, current_limit: 1193, velocity_limit: 350}
  XM540-W150:
    family: XM540
    page: https://emanual.robotis.com/docs/en/dxl/x/xm540-w150/
    aliases: [XM540-W150-T, XM540-W150-R]
    motor: {no_load_rpm: 53, stall_torque_nm: 7.3, stall_current_a: 4.4}
    firmware:
      "2.0": {model_number: 1130, velocity_limit: 230}
  XM540-W270:
    family: XM540
    page: https://emanual.robotis.com/docs/en/dxl/x/xm540-w270/
    aliases: [XM540-W270-T, XM540-W270-R]
    motor: {no_load_rpm: 30, stall_torque_nm: 10.6, stall_current_a: 4.4}
    firmware:
      "2.0": {model_number: 1120, velocity_limit: 128}
  XH430-W210:
    family: XH430
    page: https://emanual.robotis.com/docs/en/dxl/x/xh430-w210/
    aliases: [XH430-W210-T, XH430-W210-R]
    motor: {rated_voltage_v: 12.0, input_voltage_v: [10.0, 14.8],
            no_load_rpm: 50, stall_torque_nm: 2.5, stall_current_a: 1.3}
    firmware:
      "2.0": {model_number: 1010, voltage_limit: [95, 160], voltage_limit_range: [95, 160],
              current_limit: 648,
              current_unit_ma: 2.69,     # unit from the XH430-W350 page (this page states none)
              velocity_limit: 360, position_gains: [0, 0, 900]}
  XH430-W350:
    family: XH430
    page: https://emanual.robotis.com/docs/en/dxl/x/xh430-w350/
    aliases: [XH430-W350-T, XH430-W350-R]
    motor: {rated_voltage_v: 12.0, input_voltage_v: [10.0, 14.8],
            no_load_rpm: 30, stall_torque_nm: 3.4, stall_current_a: 1.3}
    firmware:
      "2.0": {model_number: 1000, voltage_limit: [95, 160], voltage_limit_range: [95, 160],
              current_limit: 648, current_unit_ma: 2.69, velocity_limit: 130, position_gains: [0, 0, 900]}
  XH430-V210:
    family: XH430
    page: https://emanual.robotis.com/docs/en/dxl/x/xh430-v210/
    aliases: [XH430-V210-R]
    motor: {rated_voltage_v: 24.0, input_voltage_v: [24.0, 24.0],
            no_load_rpm: 52, stall_torque_nm: 2.6, stall_current_a: 0.7}
    firmware:
      "2.0": {model_number: 1050, voltage_limit: [110, 300], voltage_limit_range: [110, 300],
              current_limit: 689,
              current_unit_ma: 1.34,     # unit from the XH430-V350 page (this page states none)
              velocity_limit: 380, position_gains: [0, 0, 800]}
  XH430-V350:
    family: XH430
    page: https://emanual.robotis.com/docs/en/dxl/x/xh430-v350/
    aliases: [XH430-V350-R]
    motor: {rated_voltage_v: 24.0, input_voltage_v: [24.0, 24.0],
            no_load_rpm: 31, stall_torque_nm: 3.3, stall_current_a: 0.7}
    firmware:
      "2.0": {model_number: 1040, voltage_limit: [110, 300], voltage_limit_range: [110, 300],
              current_limit: 689, current_unit_ma: 1.34, velocity_limit: 135, position_gains: [0, 0, 800]}
  XH540-W150:
    family: XH540
    page: https://emanual.robotis.com/docs/en/dxl/x/xh540-w150/
    aliases: [XH540-W150-T, XH540-W150-R]
    motor: {rated_voltage_v: 12.0, input_voltage_v: [10.0, 14.8],
            no_load_rpm: 70, stall_torque_nm: 7.1, stall_current_a: 4.9}
    firmware:
      "2.0": {model_number: 1110, voltage_limit: [95, 160], voltage_limit_range: [95, 160], velocity_limit: 300}
  XH540-W270:
    family: XH540
    page: https://emanual.robotis.com/docs/en/dxl/x/xh540-w270/
    aliases: [XH540-W270-T, XH540-W270-R]
    motor: {rated_voltage_v: 12.0, input_voltage_v: [10.0, 14.8],
            no_load_rpm: 39, stall_torque_nm: 9.9, stall_current_a: 4.9}
    firmware:
      "2.0": {model_number: 1100, voltage_limit: [95, 160], voltage_limit_range: [95, 160], velocity_limit: 167}
  XH540-V150:
    family: XH540
    page: https://emanual.robotis.com/docs/en/dxl/x/xh540-v150/
    aliases: [XH540-V150-R]
    motor: {rated_voltage_v: 24.0, input_voltage_v: [24.0, 24.0],
            no_load_rpm: 60, stall_torque_nm: 6.4, stall_current_a: 2.4}
    firmware:
      "2.0": {model_number: 1150, voltage_limit: [110, 300], voltage_limit_range: [110, 300],
              velocity_limit: 230}
  XH540-V270:
    family: XH540
    page: https://emanual.robotis.com/docs/en/dxl/x/xh540-v270/
    aliases: [XH540-V270-R]
    motor: {rated_voltage_v: 24.0, input_voltage_v: [24.0, 24.0],
            no_load_rpm: 34, stall_torque_nm: 9.2, stall_current_a: 2.4}
    firmware:
      "2.0": {model_number: 1140, voltage_limit: [110, 300], voltage_limit_range: [110, 300],
              velocity_limit: 128}
  MX-28:
    family: MX
    # Protocol 1.0 page: .../mx/mx-28/, Protocol 2.0 ("MX(2.0)") page: .../mx/mx-28-2/. Ships with 1.0.
    page: https://emanual.robotis.com/docs/en/dxl/mx/mx-28-2/
    aliases: [MX-28AT, MX-28AR, MX-28T, MX-28R, MX28]
    default_protocol: 1.0
    motor: {no_load_rpm: 55, stall_torque_nm: 2.5, stall_current_a: 1.4}
    firmware:
      "1.0": {model_number: 29}
      "2.0": {model_number: 30, velocity_limit: 230, operating_modes: [1, 3, 4, 16]}  # no current sensing
  MX-64:
    family: MX
    page: https://emanual.robotis.com/docs/en/dxl/mx/mx-64-2/
    aliases: [MX-64AT, MX-64AR, MX-64T, MX-64R, MX64]
    default_protocol: 1.0
    motor: {no_load_rpm: 63, stall_torque_nm: 6.0, stall_current_a: 4.1}
    firmware:
      "1.0": {model_number: 310, current: true}
      "2.0": {model_number: 311, current_limit: 1941, current_unit_ma: 3.36, velocity_limit: 435}
  MX-106:
    family: MX
    page: https://emanual.robotis.com/docs/en/dxl/mx/mx-106-2/
    aliases: [MX-106T, MX-106R, MX106]
    default_protocol: 1.0
    motor: {no_load_rpm: 45, stall_torque_nm: 8.4, stall_current_a: 5.2}
    firmware:
      "1.0": {model_number: 320, current: true, drive_mode: true}   # Drive Mode (10): dual-servo setting
      "2.0": {model_number: 321, current_limit: 2047, current_unit_ma: 3.36, velocity_limit: 360}
  AX-12A:
    family: AX
    page: https://emanual.robotis.com/docs/en/dxl/ax/ax-12a/
    aliases: [AX-12, AX12A, AX12, AX-12+]
    motor: {no_load_rpm: 59, stall_torque_nm: 1.5, stall_current_a: 1.5}
    firmware:
      "1.0": {model_number: 12, temperature_limit: 70, max_torque: 1023}
  AX-18A:
    family: AX
    page: https://emanual.robotis.com/docs/en/dxl/ax/ax-18a/
    aliases: [AX-18F, AX18A, AX-18]
    motor: {no_load_rpm: 97, stall_torque_nm: 1.8, stall_current_a: 2.2}
    firmware:
      "1.0": {model_number: 18, temperature_limit: 75, max_torque: 983}
