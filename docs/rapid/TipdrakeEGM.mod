MODULE TipdrakeEGM
    !------------------------------------------------------------------------------------
    ! Joint streaming from tipdrake (the PC) to ROB_1 over Externally Guided Motion.
    ! Sequence as in tipdrake's egm.md: UdpUc device -> MoveAbsJ to a fine point ->
    ! EGMReset, EGMGetId -> EGMSetupUC \Joint \CommTimeout -> EGMActJoint -> EGMRunJoint
    ! EGM_STOP_HOLD \NoWaitCond -> wait for a stop -> EGMStop -> EGMReset.
    !
    ! Before loading: Configuration > Communication > Transmission Protocol, add
    !   Name "TIPDRAKE_PC", Type "UDPUC", Remote Address = the PC's IP, Remote port = 6510
    ! (the PC's HardwareStationConfig.egm.port). Written from the protocol facts; check it
    ! on the controller (RobotWare 6.x/7.x with the EGM option) before trusting it.
    !------------------------------------------------------------------------------------

    ! Set TRUE from the FlexPendant (or map it to a signal) to end the EGM run.
    PERS bool tipdrake_stop := FALSE;

    VAR egmident egm_id;
    ! Convergence window per joint, deg. With \NoWaitCond the run does not end on
    ! convergence; the window still matters for EGMStop.
    CONST egm_minmax egm_conv := [-0.1, 0.1];
    ! Start pose: finger horizontal behind the object (replace with the scenario's q0, deg).
    CONST jointtarget jt_start := [[0, 0, 0, 0, 30, 0], [9E9, 9E9, 9E9, 9E9, 9E9, 9E9]];
    ! Seconds without a PC message before error 41822 (ERR_UDPUC_COMM). The PC side stops
    ! commanding motion on its own after 0.1 s; this is the controller's backstop.
    CONST num comm_timeout := 1;

    PROC main()
        tipdrake_stop := FALSE;
        MoveAbsJ jt_start, v50, fine, tool0;
        EGMReset egm_id;
        EGMGetId egm_id;
        EGMSetupUC ROB_1, egm_id, "default", "TIPDRAKE_PC" \Joint \CommTimeout:=comm_timeout;
        ! 4 ms sample rate; MaxSpeedDeviation raised from its 1 deg/s default (egm.md).
        EGMActJoint egm_id \J1:=egm_conv \J2:=egm_conv \J3:=egm_conv
            \J4:=egm_conv \J5:=egm_conv \J6:=egm_conv
            \SampleRate:=4 \MaxPosDeviation:=1000 \MaxSpeedDeviation:=20;
        TPWrite "TipdrakeEGM: streaming, waiting for tipdrake";
        EGMRunJoint egm_id, EGM_STOP_HOLD \NoWaitCond \J1 \J2 \J3 \J4 \J5 \J6
            \CondTime:=1 \RampInTime:=0.05 \PosCorrGain:=1;
        ! Runs until the operator stops it or the link drops (the state leaves RUNNING).
        WaitUntil tipdrake_stop OR EGMGetState(egm_id) <> EGM_STATE_RUNNING;
        EGMStop egm_id, EGM_STOP_HOLD;
        EGMReset egm_id;
        TPWrite "TipdrakeEGM: stopped";
    ERROR
        IF ERRNO = ERR_UDPUC_COMM THEN
            ! No EgmSensor from the PC within comm_timeout: tipdrake stopped or the
            ! network is down. Hold and end the session cleanly.
            TPWrite "TipdrakeEGM: no data from the PC (error 41822), stopping";
            EGMStop egm_id, EGM_STOP_HOLD;
            EGMReset egm_id;
            RETURN;
        ENDIF
        RAISE;
    ENDPROC
ENDMODULE
