G21         ; Set units to mm
G90         ; Absolute positioning
G1 Z2.54 F2540      ; Move to clearance level

;
; Operation:    0
; Name:
; Type:         Pocket
; Paths:        1
; Direction:    Conventional
; Cut Depth:    0.5
; Pass Depth:   0.5
; Plunge rate:  127
; Cut rate:     1016
;

; Path 0
; Rapid to initial position
G1 X-5.0000 Y-5.0000 F2540
G1 Z0.0000
; plunge
G1 Z-0.5000 F127
; cut
G1 X5.0000 Y-5.0000 F1016
G1 X5.0000 Y5.0000
G1 X-5.0000 Y5.0000
G1 X-5.0000 Y-5.0000
G1 X-2.5 Y-2.5
X2.5 Y-2.5
X2.5 Y2.5
X-2.5 Y2.5
X-2.5 Y-2.5
; Retract
G1 Z2.5400 F2540
M2
