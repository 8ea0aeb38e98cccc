# Ziegler-Nichols' ultimate-gain rule for G(s) = 1/(s+1)^3: the phase is -180 deg at
# omega = sqrt(3) rad/s, where |G| = 1/8, so Ku = 8 and Tu = 2 pi / sqrt(3) = 3.628 s;
# kp = 0.6 Ku, ki = kp / (Tu / 2), kd = kp Tu / 8.
gains:
  pid.kp: 4.8
  pid.ki: 2.6464
  pid.kd: 2.1766
