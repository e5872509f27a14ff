"""Simulation: free-flying camera, MuJoCo closed loop, measurements, scenarios, plots and video.

Submodules are imported explicitly (``from qpservo.sim import free_camera``) so that importing this
package stays light; MuJoCo is only loaded by the modules that need it.
"""
