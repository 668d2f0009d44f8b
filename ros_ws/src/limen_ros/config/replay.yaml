# The replay node's settings; the bag is given per run (replay.launch.py bag:=...).
limen_replay:
  ros__parameters:
    rate: 1.0               # times the recorded rate; 0 as fast as possible
    exclude: ""             # topics not played, by last name (obs,action,reward) or full name
    start_delay_s: 1.0
    loop: false
    wait_subscribers_s: 10.0
