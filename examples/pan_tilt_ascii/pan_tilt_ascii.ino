// A pan/tilt head for `ease track --device PORT --protocol ascii`: two hobby servos on an
// Arduino-class board (Uno, Nano, ESP32 with ESP32Servo).  Wiring: pan servo signal on pin 9,
// tilt servo signal on pin 10, servo power from its own 5-6 V supply (not the board's 5 V pin),
// grounds joined.
//
// The protocol (docs/hardware.md): one line per command at 115200 baud 8N1,
//   M <pan> <tilt> <zoom>   speeds in whole percent of top speed, -100..100
//                           (pan + right, tilt + up; zoom is ignored here)
//   S                       stop
// The head keeps moving at the last speeds until the next line, and stops by itself when no
// line arrives for WATCHDOG_MS (a crashed or unplugged host cannot leave it sweeping).
// Servos take positions, not speeds: the sketch integrates the speed into an angle.

#include <Servo.h>

const int PAN_PIN = 9, TILT_PIN = 10;
const float TOP_DEG_PER_S = 60.0;              // the angle speed 100 means
const float PAN_MIN = 10, PAN_MAX = 170;       // soft limits, degrees
const float TILT_MIN = 40, TILT_MAX = 140;
const unsigned long WATCHDOG_MS = 500;

Servo pan, tilt;
float panDeg = 90, tiltDeg = 90;
float panSpeed = 0, tiltSpeed = 0;             // percent of top speed
unsigned long lastLine = 0, lastStep = 0;
char line[32];
byte len = 0;

void setup() {
  Serial.begin(115200);
  pan.attach(PAN_PIN);
  tilt.attach(TILT_PIN);
  pan.write(panDeg);
  tilt.write(tiltDeg);
  lastStep = millis();
}

void handle(char *cmd) {
  int p, t, z;
  if (strcmp(cmd, "S") == 0) {
    panSpeed = tiltSpeed = 0;
  } else if (sscanf(cmd, "M %d %d %d", &p, &t, &z) == 3 && abs(p) <= 100 && abs(t) <= 100 && abs(z) <= 100) {
    panSpeed = p;
    tiltSpeed = t;
  } else {
    return;                                    // not a command: ignored, as ease's decoder rejects it
  }
  lastLine = millis();
}

void loop() {
  while (Serial.available()) {
    char c = Serial.read();
    if (c == '\n') {
      line[len] = 0;
      if (len && line[len - 1] == '\r') line[len - 1] = 0;
      handle(line);
      len = 0;
    } else if (len < sizeof(line) - 1) {
      line[len++] = c;
    } else {
      len = 0;                                 // a line too long: dropped
    }
  }
  unsigned long now = millis();
  if (now - lastLine > WATCHDOG_MS) panSpeed = tiltSpeed = 0;
  float dt = (now - lastStep) / 1000.0;
  lastStep = now;
  // + pan turns the camera right; flip the sign here (or use --invert-pan) if your mount mirrors it
  panDeg = constrain(panDeg - panSpeed / 100.0 * TOP_DEG_PER_S * dt, PAN_MIN, PAN_MAX);
  tiltDeg = constrain(tiltDeg + tiltSpeed / 100.0 * TOP_DEG_PER_S * dt, TILT_MIN, TILT_MAX);
  pan.write((int)(panDeg + 0.5));
  tilt.write((int)(tiltDeg + 0.5));
  delay(5);
}
