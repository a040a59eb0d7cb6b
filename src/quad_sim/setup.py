"""Install rules for the quad_sim ament_python package."""

from glob import glob

from setuptools import find_packages, setup

PACKAGE = 'quad_sim'

setup(
    name=PACKAGE,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + PACKAGE]),
        ('share/' + PACKAGE, ['package.xml']),
        ('share/' + PACKAGE + '/config', glob('config/*.yaml')),
        ('share/' + PACKAGE + '/scenarios', glob('scenarios/*.yaml')),
    ],
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='APF quadrotor maintainers',
    maintainer_email='maintainers@apf-quadrotor.invalid',
    description=(
        '6-DOF quadrotor simulator (Corke model) and scenario worlds.'
    ),
    license='Apache-2.0',
    entry_points={
        'console_scripts': [
            'quad_sim_node = quad_sim.node:main',
        ],
    },
)
