<?xml version="1.0"?>
<!--
  cfbs dialect: the adaptive command-filtered block backstepping (CFBS) flight controller and the
  sim-bridge F-16 simulator. Includes common.xml (which includes standard.xml and minimal.xml;
  keep all four files in this folder, includes resolve relative to it).

  Conventions: SI units and radians everywhere; arrays of three are the strict-feedback channels
  x1 = [alpha, beta, mu] (angle of attack, sideslip, wind-axis bank) and x2 = [p, q, r] (body
  rates), or the surfaces [aileron, elevator, rudder]. Message ids 52000-52099 are reserved for
  this dialect.
-->
<mavlink>
  <include>common.xml</include>
  <enums>
    <enum name="CFBS_STATUS_FLAGS" bitmask="true">
      <description>Controller state bits of CFBS_STATUS.flags.</description>
      <entry value="1" name="CFBS_STATUS_FLAGS_ENGAGED">
        <description>The controller is engaged and its outputs drive the surfaces.</description>
      </entry>
      <entry value="2" name="CFBS_STATUS_FLAGS_VEHICLE_LINK_ALIVE">
        <description>Vehicle (simulator) state messages are arriving within their timeout.</description>
      </entry>
      <entry value="4" name="CFBS_STATUS_FLAGS_FAULT">
        <description>Fault: the controller has tripped (for instance a non-finite or out-of-envelope state) and outputs the trim.</description>
      </entry>
      <entry value="8" name="CFBS_STATUS_FLAGS_ADAPTATION_PAUSED">
        <description>Adaptation of the network weights is paused (weights frozen).</description>
      </entry>
      <entry value="16" name="CFBS_STATUS_FLAGS_SETPOINT_CLAMPED">
        <description>The last setpoint was clamped to the flight envelope.</description>
      </entry>
      <entry value="32" name="CFBS_STATUS_FLAGS_STATE_REFUSED">
        <description>The link guard refused the last vehicle state (not decodable or implausible): the last good command is held, then the trim.</description>
      </entry>
    </enum>
    <enum name="CFBS_SATURATION_FLAGS" bitmask="true">
      <description>Surfaces at their position limits, bits of CFBS_STATUS.saturated.</description>
      <entry value="1" name="CFBS_SATURATION_FLAGS_AILERON">
        <description>Aileron at its limit.</description>
      </entry>
      <entry value="2" name="CFBS_SATURATION_FLAGS_ELEVATOR">
        <description>Elevator at its limit.</description>
      </entry>
      <entry value="4" name="CFBS_SATURATION_FLAGS_RUDDER">
        <description>Rudder at its limit.</description>
      </entry>
    </enum>
  </enums>
  <messages>
    <message id="52000" name="CFBS_SETPOINT">
      <description>Wind-axis attitude and airspeed setpoint for the CFBS controller. A NaN field keeps the value currently in force. The controller clamps the setpoint to its flight envelope and reports the result in CFBS_STATUS.x1_cmd.</description>
      <field type="uint32_t" name="time_boot_ms" units="ms">Sender time since its boot.</field>
      <field type="uint8_t" name="target_system">System ID of the controller.</field>
      <field type="uint8_t" name="target_component">Component ID of the controller.</field>
      <field type="float" name="alpha" units="rad">Angle of attack setpoint. NaN: keep the current value.</field>
      <field type="float" name="beta" units="rad">Sideslip setpoint. NaN: keep the current value.</field>
      <field type="float" name="mu" units="rad">Wind-axis (velocity-vector) bank angle setpoint. NaN: keep the current value.</field>
      <field type="float" name="airspeed" units="m/s">True airspeed setpoint. NaN: keep the current value.</field>
    </message>
    <message id="52001" name="CFBS_STATUS">
      <description>CFBS controller status for one control step: measured, commanded and filtered states, tracking errors, compensated errors, adaptive network estimates and the surface commands. All arrays of three: x1 channels are [alpha, beta, mu], x2 channels are [p, q, r].</description>
      <field type="uint64_t" name="time_usec" units="us">Simulation time of the vehicle state this step answered (HIL_STATE_QUATERNION.time_usec).</field>
      <field type="float[3]" name="x1" units="rad">Measured [alpha, beta, mu].</field>
      <field type="float[3]" name="x1_cmd" units="rad">Commanded [alpha, beta, mu] after the envelope clamp.</field>
      <field type="float[3]" name="yc" units="rad">Prefiltered (command-filtered) [alpha, beta, mu] command.</field>
      <field type="float[3]" name="x2" units="rad/s">Measured body rates [p, q, r].</field>
      <field type="float[3]" name="x2c" units="rad/s">Filtered virtual control (body-rate command) [p, q, r].</field>
      <field type="float[3]" name="x1_tilde" units="rad">Tracking error x1 - yc.</field>
      <field type="float[3]" name="z1" units="rad">Compensated tracking error of the x1 block (x1_tilde - xi1).</field>
      <field type="float[3]" name="z2" units="rad/s">Compensated tracking error of the x2 block.</field>
      <field type="float[3]" name="xi1" units="rad">Command-filter compensating signal of the x1 block.</field>
      <field type="float[3]" name="delta1_hat" units="rad/s">Estimate of the x1-channel uncertainty block 1 uses (the networks plus the first-block bias and observer; on [alpha_dot, beta_dot, mu_dot]).</field>
      <field type="float[3]" name="delta2_hat" units="rad/s/s">Network estimate of the x2-channel uncertainty (on [p_dot, q_dot, r_dot]).</field>
      <field type="float[3]" name="x1_dot_model" units="rad/s">Nominal model's f1 + g1 x2 (predicted [alpha_dot, beta_dot, mu_dot]).</field>
      <field type="float[3]" name="x2_dot_model" units="rad/s/s">Nominal model's f2 + g2 u (predicted [p_dot, q_dot, r_dot]).</field>
      <field type="float" name="w1_norm">Frobenius norm of the x1-block network weights.</field>
      <field type="float" name="w2_norm">Frobenius norm of the x2-block network weights.</field>
      <field type="float[3]" name="surfaces" units="rad">Surface commands [aileron, elevator, rudder] after the limits.</field>
      <field type="float" name="throttle">Throttle command, 0..1.</field>
      <field type="uint8_t" name="saturated" display="bitmask">Surfaces at their limits (CFBS_SATURATION_FLAGS): bit 0 aileron, bit 1 elevator, bit 2 rudder.</field>
      <field type="uint8_t" name="flags" display="bitmask">Controller state (CFBS_STATUS_FLAGS): bit 0 engaged, bit 1 vehicle link alive, bit 2 fault (trim output), bit 3 adaptation paused, bit 4 setpoint clamped, bit 5 state refused by the link guard.</field>
      <extensions/>
      <field type="uint32_t" name="stale_states">Vehicle states dropped as older than the newest accepted one (late or reordered), since start.</field>
      <field type="uint32_t" name="refused_states">Vehicle states refused by the link guard (not decodable or implausible), since start.</field>
      <field type="uint32_t" name="time_resets">Sim-time gaps and jumps that reset the filters, since start.</field>
      <field type="uint32_t" name="foreign_datagrams">Datagrams on the vehicle port from other senders than the locked simulator (ignored), since start.</field>
      <field type="uint32_t" name="link_losses">Times the vehicle link was declared lost, since start.</field>
    </message>
    <message id="52002" name="CFBS_SIM_TRUTH">
      <description>Simulator ground truth, sent beside HIL_STATE_QUATERNION. The "now" fields describe the aircraft at time_usec; the derivative and disturbance fields describe the state sent in the accompanying HIL_STATE_QUATERNION (sim time state_time_usec), which lags time_usec when the simulator delays the state.</description>
      <field type="uint64_t" name="time_usec" units="us">Simulation time now.</field>
      <field type="float[3]" name="x1" units="rad">True [alpha, beta, mu] now.</field>
      <field type="float[3]" name="x2" units="rad/s">True body rates [p, q, r] now.</field>
      <field type="float" name="airspeed" units="m/s">True airspeed now.</field>
      <field type="float[3]" name="surfaces" units="rad">Actual surface positions [aileron, elevator, rudder] now.</field>
      <field type="float" name="throttle">Throttle applied now, 0..1.</field>
      <field type="uint64_t" name="state_time_usec" units="us">Simulation time of the state sent in the accompanying HIL_STATE_QUATERNION (its time_usec).</field>
      <field type="float[3]" name="x1_dot" units="rad/s">True [alpha_dot, beta_dot, mu_dot] of that state, disturbance included.</field>
      <field type="float[3]" name="x2_dot" units="rad/s/s">True [p_dot, q_dot, r_dot] of that state, disturbance included.</field>
      <field type="float[3]" name="disturbance_x1" units="rad/s">Disturbance added to [alpha_dot, beta_dot, mu_dot] at that state's time.</field>
      <field type="float[3]" name="disturbance_x2" units="rad/s/s">Disturbance added to [p_dot, q_dot, r_dot] at that state's time.</field>
      <field type="uint8_t" name="lockstep">1: the simulator waits for the answer to this state before the next frame (lockstep); 0: real time.</field>
    </message>
  </messages>
</mavlink>
