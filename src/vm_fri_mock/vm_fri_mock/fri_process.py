"""Entry of a bridge's FRI process; started by vm_fri_mock.bridge.RemoteProcess, not by users."""

import sys

from vm_fri_mock.bridge.remote_process import child_main

if __name__ == '__main__':
    sys.exit(child_main(int(sys.argv[1]), int(sys.argv[2])))
